// Shared by every <module>_interface.h: lets one header describe push-constant
// structs for both GLSL and C++.
//   PX_ADDR  a buffer device address: uint64_t in C++, uvec2 in GLSL (cast
//            with PxU32(addr) etc.; no shaderInt64 needed). 8 bytes, align 8.
//   PX_SHADERIO_BEGIN / PX_SHADERIO_END  put the structs in px::shaderio in C++.
//   PX_ZERO  `= 0` in C++, nothing in GLSL: padding fields that push constants
//            filled by field name (designated initializers) leave out.
//
// Each kernel is declared once, in the C++ part of its module's header:
//   inline constexpr KernelDecl<ReducePush> kReduce{"gpu/reduce", 0, {PX_REDUCE_WG, 1, 1}};
// (registry name, storage-buffer bindings, workgroup size; the push type is
// the template argument, NoPush for none). A workgroup size of 0 in a
// dimension means "set by a specialization constant" (local_size_x_id).
// Kernel creation checks all of it against the SPIR-V's reflection.
#ifndef PX_COMMON_INTERFACE_H
#define PX_COMMON_INTERFACE_H
#ifdef __cplusplus
#include <cstddef>
#include <cstdint>
#define PX_ADDR uint64_t
#define PX_UINT uint32_t
#define PX_INT int32_t
#define PX_FLOAT float
#define PX_SHADERIO_BEGIN namespace px::shaderio {
#define PX_SHADERIO_END }
#define PX_ZERO = 0
namespace px::shaderio {
struct NoPush {};
template <class Push>
struct KernelDecl {
  using push_type = Push;
  const char* name;      // "<module>/<stem>", the registry name
  uint32_t buffers;      // storage-buffer bindings 0..buffers-1 of set 0
  uint32_t local[3];     // workgroup size; 0 = from a specialization constant
};
}  // namespace px::shaderio
#else
#define PX_ADDR uvec2
#define PX_UINT uint
#define PX_INT int
#define PX_FLOAT float
#define PX_SHADERIO_BEGIN
#define PX_SHADERIO_END
#define PX_ZERO
#endif
#endif
