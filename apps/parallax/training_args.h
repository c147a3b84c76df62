#pragma once
// The options the training commands share (nerf train, splat train),
// declared once: --eval-at, --checkpoint-every, --resume, --deterministic.
#include <CLI/CLI.hpp>
#include <cstdint>
#include <string>
#include <vector>

namespace px::cli {

struct TrainingArgs {
  std::vector<uint32_t> eval_at;  // also score the held-out split after these steps
  uint32_t checkpoint_every = 0;  // 0 = no checkpoints
  std::string resume;             // the model to continue from
  bool deterministic = false;     // bit-identical reruns
};

// How a command words the shared options.
struct TrainingHelp {
  const char* steps;          // "steps" or "iterations"
  const char* split;          // the held-out split, e.g. "val (or test)"
  const char* example;        // --eval-at's example, e.g. "500,2000"
  const char* checkpoint;     // --checkpoint-every: what is written every N steps
  const char* resume;         // --resume: what it starts from
  const char* deterministic;  // --deterministic: how reruns become bit-identical
};

void add_training_options(CLI::App& cmd, TrainingArgs& a, const TrainingHelp& h);

}  // namespace px::cli
