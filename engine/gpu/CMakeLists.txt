px_add_shaders(gpu reduce.comp scan.comp radix_upsweep.comp radix_scan.comp radix_scatter.comp mem_probe.comp)

add_library(px_gpu STATIC context.cpp buffer.cpp kernel.cpp stream.cpp spirv_reflect.cpp
            primitives.cpp radix_sort.cpp probe.cpp)
target_link_libraries(px_gpu PUBLIC px_core Vulkan::Vulkan px_kernels)
