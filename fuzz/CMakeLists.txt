# libFuzzer targets (clang only): cmake -S . -B build/fuzz -DCMAKE_CXX_COMPILER=clang++ -DFLEXDEM_BUILD_FUZZ=ON
# The reader and the schema are compiled here with the fuzzer's instrumentation, toml++ header-only
# so that its parser is instrumented too.
add_executable(flexdem_fuzz_config config_fuzz.cpp
  ${PROJECT_SOURCE_DIR}/src/io/config_reader.cpp
  ${PROJECT_SOURCE_DIR}/src/lab/config_schema.cpp
  ${PROJECT_SOURCE_DIR}/src/contact/contact_law.cpp)
target_include_directories(flexdem_fuzz_config PRIVATE ${PROJECT_SOURCE_DIR}/src)
target_compile_definitions(flexdem_fuzz_config PRIVATE TOML_HEADER_ONLY=1 FLEXDEM_VERSION="${PROJECT_VERSION}")
target_compile_options(flexdem_fuzz_config PRIVATE -g -O1 -fsanitize=fuzzer,address,undefined
  -fno-sanitize-recover=all -fno-omit-frame-pointer)
target_link_options(flexdem_fuzz_config PRIVATE -fsanitize=fuzzer,address,undefined)
target_link_libraries(flexdem_fuzz_config PRIVATE fmt::fmt flexdem_warnings)
