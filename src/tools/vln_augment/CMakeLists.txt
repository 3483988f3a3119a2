# vln_augment: a trained speaker writes one instruction per augmentation path.
if(TARGET vln_train)
  vln_add_tool(vln_augment SOURCES main.cpp LIBS vln::decode)
endif()
