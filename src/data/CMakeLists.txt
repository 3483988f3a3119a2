# data: R2R episodes and splits, feature store (TSV + binary cache), dataset directories.
# The tokenizer (sentencepiece) is another engineer's file; it joins the module once it exists.
set(vln_data_sources episode.cpp features.cpp feature_cache.cpp base64.cpp cache_stamp.cpp dataset.cpp pyjson.cpp generated_instructions.cpp)
set(vln_data_private_deps)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/tokenizer.cpp)
  list(APPEND vln_data_sources tokenizer.cpp word_vectors.cpp)
  # sentencepiece lives in its own dlopen()ed module (RTLD_LOCAL | RTLD_DEEPBIND): its embedded
  # protobuf-lite clashes with LibTorch's libprotobuf when both are in the global scope.
  add_library(vln_sentencepiece MODULE sentencepiece_shim.cpp)
  target_link_libraries(vln_sentencepiece PRIVATE PkgConfig::SENTENCEPIECE vln_warnings)
  set_target_properties(vln_sentencepiece PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/lib)
  install(TARGETS vln_sentencepiece LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
  list(APPEND vln_data_private_deps ${CMAKE_DL_LIBS})
endif()
vln_add_module(data
  SOURCES ${vln_data_sources}
  PUBLIC_DEPS vln::core
  PRIVATE_DEPS ${vln_data_private_deps})
if(TARGET vln_sentencepiece)
  add_dependencies(vln_data vln_sentencepiece)
  target_compile_definitions(vln_data PRIVATE
    VLN_SPM_MODULE_PATH="$<TARGET_FILE:vln_sentencepiece>")
endif()
