# The two set-up commands of the README, and the build they share.
#   make run    install dependencies, build, start the main job
#   make test   install dependencies, build, run every test (and, with
#               clang-14 installed, each fuzz target for FUZZ_TEST_SECONDS)
# Checks beyond `make test` (docs/server.md, "Reliability"):
#   make fuzz      libFuzzer on every fuzz target for FUZZ_SECONDS each (clang-14)
#   make tsan      ThreadSanitizer build; server, engine and CLI tests
#   make sanitize  AddressSanitizer + UBSan build; every test
#   make soak      the soak and crash loops in their long form
BUILD ?= build
JOBS ?= $(shell nproc)
CMAKE_FLAGS ?=
FUZZ_SECONDS ?= 60
FUZZ_TEST_SECONDS ?= 8
# make test fuzzes from a fixed seed, so that a clean clone mutates the same
# inputs in the same order (a CI failure reproduces); make fuzz explores.
FUZZ_FLAGS ?=
FUZZ_TARGETS = router config safetensors weights_json checkpoint metrics
CLANG ?= clang-14
CLANGXX ?= clang++-14

.PHONY: deps build run test bench fuzz fuzz-build tsan sanitize soak clean

deps:
	scripts/install-deps.sh

$(BUILD)/build.ninja:
	cmake -S . -B $(BUILD) -G Ninja -DCMAKE_BUILD_TYPE=Release $(CMAKE_FLAGS)

build: deps $(BUILD)/build.ninja
	cmake --build $(BUILD) -j $(JOBS)

# The main job: the server and its dashboard on a local data directory (runs/).
run: build
	$(BUILD)/server/spikefly serve --data runs

# The soak loops run in their short form (label soak); the long form is `make soak`.
test: build
	ctest --test-dir $(BUILD) --output-on-failure -j $(JOBS)
	@if command -v $(CLANGXX) >/dev/null 2>&1; then \
	  $(MAKE) --no-print-directory fuzz FUZZ_SECONDS=$(FUZZ_TEST_SECONDS) FUZZ_FLAGS=-seed=1; \
	else echo "make test: $(CLANGXX) not installed, libFuzzer runs skipped (the corpus replays ran)"; fi

bench: build
	$(BUILD)/tests/spikefly_bench

# libFuzzer (clang-14, ASan + UBSan) on each target for FUZZ_SECONDS, from
# the seed corpus in tests/fuzz/corpus/<target>; new inputs collect in
# build-fuzz/corpus/<target>, crashes in build-fuzz/crashes/.
fuzz-build: deps
	cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_COMPILER=$(CLANG) \
	  -DCMAKE_CXX_COMPILER=$(CLANGXX) -DSPIKEFLY_FUZZ=ON -DSPIKEFLY_ARCH= $(CMAKE_FLAGS)
	cmake --build build-fuzz -j $(JOBS) $(addprefix --target fuzz_,$(FUZZ_TARGETS))

fuzz: fuzz-build
	@mkdir -p build-fuzz/crashes
	@set -e; for t in $(FUZZ_TARGETS); do \
	  mkdir -p build-fuzz/corpus/$$t; \
	  echo "fuzz_$$t: $(FUZZ_SECONDS) s"; \
	  ASAN_OPTIONS=detect_leaks=0 build-fuzz/tests/fuzz/fuzz_$$t -max_total_time=$(FUZZ_SECONDS) $(FUZZ_FLAGS) -rss_limit_mb=3072 \
	    -timeout=60 -print_final_stats=1 -artifact_prefix=build-fuzz/crashes/$$t- \
	    build-fuzz/corpus/$$t tests/fuzz/corpus/$$t 2>build-fuzz/fuzz_$$t.log \
	    || { tail -40 build-fuzz/fuzz_$$t.log; exit 1; }; \
	  grep -E "stat::number_of_executed_units|stat::peak_rss_mb" build-fuzz/fuzz_$$t.log | tr '\n' ' '; echo; \
	done

# ThreadSanitizer: no target_clones (SPIKEFLY_TSAN turns them off). Only
# what the server, engine and CLI tests run is built.
TSAN_TARGETS = spikefly engine_test server_unit_test server_test server_hardening_test gridworld_server_test \
  serve_process_test
tsan: deps
	cmake -S . -B build-tsan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSPIKEFLY_TSAN=ON $(CMAKE_FLAGS)
	cmake --build build-tsan -j $(JOBS) --target $(TSAN_TARGETS)
	TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1 suppressions=$(CURDIR)/tests/tsan.supp" \
	  ctest --test-dir build-tsan --output-on-failure -j $(JOBS) -L "server|engine|cli" -LE "soak|browser"

# ASan + UBSan build of everything, tests included.
sanitize: deps
	cmake -S . -B build-asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSPIKEFLY_SANITIZE=ON $(CMAKE_FLAGS)
	cmake --build build-asan -j $(JOBS)
	ctest --test-dir build-asan --output-on-failure -j $(JOBS) -LE "soak|browser"

# The soak and crash loops in their long form (minutes).
soak: build
	SPIKEFLY_SOAK=long ctest --test-dir $(BUILD) --output-on-failure -L soak

clean:
	rm -rf $(BUILD) build-asan build-tsan build-fuzz
