# cmake -DOUT=file.cpp -DINPUTS="a.json;b.json" -P PxEmbedText.cmake
# Writes a C++ table of {name, file name, text} for px::scene::shipped_scenes().
set(body "// Generated from scenes/*.json by cmake/PxEmbedText.cmake. Do not edit.\n#include \"scene/scene.h\"\nnamespace px::scene {\nstd::vector<ShippedScene> shipped_scenes() {\n  return {\n")
foreach(f IN LISTS INPUTS)
  file(READ ${f} text)
  get_filename_component(stem ${f} NAME_WE)
  get_filename_component(name ${f} NAME)
  string(APPEND body "    {\"${stem}\", \"${name}\", R\"PXSCENE(${text})PXSCENE\"},\n")
endforeach()
string(APPEND body "  };\n}\n}  // namespace px::scene\n")
file(WRITE ${OUT}.tmp "${body}")
file(COPY_FILE ${OUT}.tmp ${OUT} ONLY_IF_DIFFERENT)
