// Shared by every <module>_interface.h: lets one header describe push-constant
// structs for both GLSL and C++.
//   PX_ADDR  a buffer device address: uint64_t in C++, uvec2 in GLSL (cast
//            with PxU32(addr) etc.; no shaderInt64 needed). 8 bytes, align 8.
#ifndef PX_COMMON_INTERFACE_H
#define PX_COMMON_INTERFACE_H
#ifdef __cplusplus
#include <cstddef>
#include <cstdint>
#define PX_ADDR uint64_t
#define PX_UINT uint32_t
#define PX_INT int32_t
#define PX_FLOAT float
#else
#define PX_ADDR uvec2
#define PX_UINT uint
#define PX_INT int
#define PX_FLOAT float
#endif
#endif
