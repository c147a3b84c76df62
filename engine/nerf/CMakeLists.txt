px_add_shaders(nerf field_fwd.comp field_bwd.comp field_bwd_atomic.comp field_bwd_det.comp wgrad.comp
               march.comp composite.comp split.comp compact.comp occ_update.comp adam.comp fma_peak.comp)

add_library(px_nerf STATIC nerf.cpp dataset.cpp gpu_field.cpp gpu_field_passes.cpp gpu_field_march.cpp gpu_field_occupancy.cpp
  gpu_field_checkpoint.cpp gpu_field_render.cpp gpu_field_testing.cpp synthetic.cpp tools.cpp)
target_link_libraries(px_nerf PUBLIC px_gpu px_io px_learn)
