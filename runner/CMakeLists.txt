add_executable(mlpgr-runner src/main.cpp)
target_link_libraries(mlpgr-runner PRIVATE mlpgr_engine CLI11::CLI11 nlohmann_json::nlohmann_json)
