#include "training_args.h"

#include "core/error.h"
#include "core/log.h"

namespace px::cli {

void add_training_options(CLI::App& cmd, TrainingArgs& a, const TrainingHelp& h) {
  cmd.add_option("--checkpoint-every", a.checkpoint_every, strf("Write %s every N %s", h.checkpoint, h.steps))
      ->check(CLI::Range(0u, 1000000u));
  cmd.add_option("--resume", a.resume, h.resume);
  cmd.add_option(
         "--eval-at", a.eval_at,
         strf("Also score the %s split after these %s, e.g. %s (metrics.json \"evaluations\", written as "
              "they come)",
              h.split, h.steps, h.example))
      ->delimiter(',');
  cmd.add_flag("--deterministic", a.deterministic, strf("Bit-identical reruns (%s)", h.deterministic));
}

}  // namespace px::cli
