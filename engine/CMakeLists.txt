# One target per module; each depends only downward: core <- gpu <- io <- algorithms.
add_subdirectory(core)
add_subdirectory(gpu)
add_subdirectory(io)
add_subdirectory(learn)
add_subdirectory(nerf)
