#!/usr/bin/env bash
# The peer of `parallax bench sfm`: COLMAP's CPU pipeline (SIFT, exhaustive
# matching, incremental mapper) on IMAGES into OUT, with the same image size
# and feature cap as ours. Prints "STAGE SECONDS" lines; the model is OUT/sparse/0.
set -euo pipefail
images=$1 out=$2 size=$3 features=$4 single=$5
mkdir -p "$out/sparse"
t() { local s=$(date +%s.%N); "$@" > "$out/log.txt" 2>&1 || { tail -5 "$out/log.txt" >&2; exit 1; }; echo "$(date +%s.%N) - $s" | bc; }
echo "features $(t colmap feature_extractor --database_path "$out/database.db" --image_path "$images" \
  --ImageReader.single_camera "$single" --SiftExtraction.use_gpu 0 \
  --SiftExtraction.max_image_size "$size" --SiftExtraction.max_num_features "$features")"
echo "matching $(t colmap exhaustive_matcher --database_path "$out/database.db" --SiftMatching.use_gpu 0)"
echo "mapping $(t colmap mapper --database_path "$out/database.db" --image_path "$images" --output_path "$out/sparse")"
