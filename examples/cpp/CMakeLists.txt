# Builds coiler_predict against the libtorch inside the installed torch wheel:
#   cmake -S examples/cpp -B build/cpp -DCMAKE_BUILD_TYPE=Release \
#         -DCMAKE_PREFIX_PATH="$(python -c 'import torch; print(torch.utils.cmake_prefix_path)')"
#   cmake --build build/cpp
# No ABI flag needed: the torch 2.13 wheel is built with the C++11 ABI (torch._C._GLIBCXX_USE_CXX11_ABI is True), g++'s
# default; its TorchConfig.cmake adds none. Its headers need C++20.
cmake_minimum_required(VERSION 3.18)
project(coiler_predict_example LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
find_package(Torch REQUIRED)

add_executable(coiler_predict coiler_predict.cpp)
target_link_libraries(coiler_predict PRIVATE torch)
target_compile_features(coiler_predict PRIVATE cxx_std_20)  # the torch 2.13 headers need C++20
