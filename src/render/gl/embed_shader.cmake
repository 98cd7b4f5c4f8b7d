# Writes OUT: a C++ file defining lhvis::kGlRayCastShaderSource, the compute shader SHADER with
# `#version 450 core` and the shared constants CONSTANTS (render/ray_constants.h) in front, so
# that C++ and GLSL read one set of #defines. Run at build time (src/CMakeLists.txt).
file(READ ${CONSTANTS} constants)
file(READ ${SHADER} shader)
set(delim "lhvis_glsl")
file(WRITE ${OUT}.tmp "// Generated from src/render/gl/ray_cast.comp and src/render/ray_constants.h; do not edit.\n"
  "namespace lhvis {\n"
  "extern const char* const kGlRayCastShaderSource;\n"
  "const char* const kGlRayCastShaderSource = R\"${delim}(#version 450 core\n${constants}\n#line 1\n${shader})${delim}\";\n"
  "}  // namespace lhvis\n")
file(COPY_FILE ${OUT}.tmp ${OUT} ONLY_IF_DIFFERENT)
file(REMOVE ${OUT}.tmp)
