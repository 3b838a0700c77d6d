# Benchmarks (configure with -DFLEXDEM_BUILD_BENCH=ON, or the `bench` preset).
#   engine_bench: whole-engine throughput (particle-steps/s) on dense packings, 1 and 2 threads.
#   micro_bench:  Google Benchmark timings of the neighbour build and the force passes.
add_executable(engine_bench engine_bench.cpp)
target_link_libraries(engine_bench PRIVATE flexdem_engine flexdem_warnings)
#   peer_bench:   flexdem's side of bench/peers/run_peers.py (periodic dense packing, LAMMPS export).
add_executable(peer_bench peer_bench.cpp)
target_link_libraries(peer_bench PRIVATE flexdem_engine flexdem_warnings)

find_package(benchmark QUIET)
if(benchmark_FOUND)
  add_executable(micro_bench micro_bench.cpp)
  target_link_libraries(micro_bench PRIVATE flexdem_engine benchmark::benchmark flexdem_warnings)
else()
  message(STATUS "Google Benchmark not found: micro_bench is not built")
endif()
#   machine_probe: the core-to-core hand-off and the load latency by working set (bench/README).
add_executable(machine_probe machine/machine_probe.cpp)
target_link_libraries(machine_probe PRIVATE flexdem_warnings)
find_package(Threads REQUIRED)
target_link_libraries(machine_probe PRIVATE Threads::Threads)
