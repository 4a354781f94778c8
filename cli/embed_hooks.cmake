# Turns hooks/* into a C++ header so that `xmap hooks install` needs no installed data files.
set(out "// Generated from hooks/ by cli/embed_hooks.cmake; do not edit.\n#pragma once\nnamespace xmap::cli {\nstruct Hook { const char* name; const char* text; };\ninline constexpr Hook kHooks[] = {\n")
foreach(h ${HOOKS})
  get_filename_component(name ${h} NAME)
  file(READ ${h} text)
  string(APPEND out "  {\"${name}\", R\"xmaphook(${text})xmaphook\"},\n")
endforeach()
string(APPEND out "};\n}  // namespace xmap::cli\n")
file(WRITE ${OUTPUT} "${out}")
