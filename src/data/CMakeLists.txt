# data: R2R episodes and splits, feature store (TSV + binary cache), dataset directories.
# The tokenizer (sentencepiece) is another engineer's file; it joins the module once it exists.
set(vln_data_sources episode.cpp features.cpp dataset.cpp pyjson.cpp)
set(vln_data_private_deps)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/tokenizer.cpp)
  list(APPEND vln_data_sources tokenizer.cpp)
  list(APPEND vln_data_private_deps PkgConfig::SENTENCEPIECE)
endif()
vln_add_module(data
  SOURCES ${vln_data_sources}
  PUBLIC_DEPS vln::core
  PRIVATE_DEPS ${vln_data_private_deps})
