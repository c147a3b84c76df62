#include "training_args.h"

#include "checks.h"
#include "core/error.h"
#include "core/log.h"

namespace px::cli {

void add_training_options(CLI::App& cmd, TrainingArgs& a, const TrainingHelp& h) {
  cmd.add_option("--checkpoint-every", a.checkpoint_every,
                 strf("Also write OUT/checkpoint every N %s (0 = by time only)", h.steps))
      ->check(CLI::Range(0u, 1000000u));
  cmd.add_option(
         "--checkpoint-minutes", a.checkpoint_minutes,
         "Write OUT/checkpoint (model, optimiser, schedule) every M minutes of wall time (default 10; "
         "0 = off); always at the end and on SIGINT/SIGTERM")
      ->check(at_least(0));
  cmd.add_option(
      "--resume", a.resume,
      strf("Continue a run: its --out folder or checkpoint folder (exactly where it stopped), or a "
           "%s (the weights only; the optimiser restarts)",
           h.model));
  cmd.add_option(
         "--eval-at", a.eval_at,
         strf("Also score the %s split after these %s, e.g. %s (metrics.json \"evaluations\", written as "
              "they come)",
              h.split, h.steps, h.example))
      ->delimiter(',');
  cmd.add_flag("--deterministic", a.deterministic, strf("Bit-identical reruns (%s)", h.deterministic));
}

}  // namespace px::cli
