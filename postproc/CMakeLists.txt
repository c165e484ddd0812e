add_executable(mlpgr-postproc src/main.cpp)
target_link_libraries(mlpgr-postproc PRIVATE mlpgr_engine CLI11::CLI11)
