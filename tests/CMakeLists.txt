find_package(GTest REQUIRED)
file(GLOB_RECURSE FLEXDEM_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(flexdem_tests ${FLEXDEM_TEST_SOURCES})
target_link_libraries(flexdem_tests PRIVATE flexdem_engine GTest::gtest GTest::gtest_main flexdem_warnings)
target_compile_definitions(flexdem_tests PRIVATE
  FLEXDEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}" FLEXDEM_BINARY="$<TARGET_FILE:flexdem>")
add_dependencies(flexdem_tests flexdem)
include(GoogleTest)
gtest_discover_tests(flexdem_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
