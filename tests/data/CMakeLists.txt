vln_add_test(test_data_episode LABEL unit SOURCES test_episode.cpp LIBS vln::data)
vln_add_test(test_data_features LABEL unit SOURCES test_features.cpp LIBS vln::data)
vln_add_test(test_data_dataset LABEL unit SOURCES test_dataset.cpp LIBS vln::data)
vln_add_test(test_data_generated_instructions LABEL unit SOURCES test_generated_instructions.cpp
  LIBS vln::data)
vln_add_test(test_data_r2r LABEL r2r SOURCES test_r2r_data.cpp LIBS vln::data)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/test_tokenizer.cpp)
  vln_add_test(test_data_tokenizer LABEL unit SOURCES test_tokenizer.cpp LIBS vln::data R2R_SUITES)
endif()
