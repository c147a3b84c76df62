#pragma once
// The options the training commands share (nerf train, splat train),
// declared once: --eval-at, --checkpoint-every, --checkpoint-minutes,
// --resume, --deterministic.
#include <CLI/CLI.hpp>
#include <cstdint>
#include <string>
#include <vector>

namespace px::cli {

struct TrainingArgs {
  std::vector<uint32_t> eval_at;   // also score the held-out split after these steps
  uint32_t checkpoint_every = 0;   // 0 = none by step count
  double checkpoint_minutes = 10;  // 0 = none by wall time; always at the end and on SIGINT/SIGTERM
  std::string resume;              // a run's --out folder, its checkpoint folder, or a model file
  bool deterministic = false;      // bit-identical reruns
};

// How a command words the shared options.
struct TrainingHelp {
  const char* steps;          // "steps" or "iterations"
  const char* split;          // the held-out split, e.g. "val (or test)"
  const char* example;        // --eval-at's example, e.g. "500,2000"
  const char* model;          // the model file in a checkpoint, e.g. "model.pxnerf"
  const char* deterministic;  // --deterministic: how reruns become bit-identical
};

void add_training_options(CLI::App& cmd, TrainingArgs& a, const TrainingHelp& h);

}  // namespace px::cli
