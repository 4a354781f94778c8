find_package(GTest REQUIRED)
include(GoogleTest)

add_subdirectory(unit)
add_subdirectory(shell)
add_subdirectory(bench)

add_test(NAME man-lint COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/lint-man.sh ${PROJECT_SOURCE_DIR}/man)
