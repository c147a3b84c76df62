#!/usr/bin/env bash
# The C++ sources in .clang-format's style.
#   scripts/format.sh          reformat in place
#   scripts/format.sh --check  list what differs and exit 1 (CI)
# Kernels (shaders/) are GLSL and keep their own layout.
set -euo pipefail
cd "$(dirname "$0")/.."
mapfile -t files < <(git ls-files 'engine/*.cpp' 'engine/*.h' 'apps/*.cpp' 'apps/*.h' 'tests/*.cpp' 'tests/*.h' \
                                  'bench/*.cpp' 'bench/*.h' 'fuzz/*.cpp')
if [ "${1:-}" = --check ]; then
  exec clang-format --dry-run -Werror "${files[@]}"
fi
clang-format -i "${files[@]}"
