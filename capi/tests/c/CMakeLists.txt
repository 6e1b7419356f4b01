# The app as an engine's CMake build takes tbn: the installed package's config, nothing else.
cmake_minimum_required(VERSION 3.16)
project(tbn_app C)
find_package(tbn CONFIG REQUIRED)
add_executable(app app.c)
target_link_libraries(app PRIVATE tbn::tbn m)
add_executable(app_shared app.c)
target_link_libraries(app_shared PRIVATE tbn::tbn_shared m)
