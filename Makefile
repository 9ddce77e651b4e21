# tandem: `make demo` runs the main job, `make test` the whole suite. Both run `make setup` first.
CARGO ?= cargo
export XDG_RUNTIME_DIR ?= /tmp/tandem-runtime

.PHONY: setup build demo test bench clean-runs

setup:
	@bash scripts/setup.sh
	@mkdir -p -m 700 $(XDG_RUNTIME_DIR)

build: setup
	$(CARGO) build --release --locked

demo: build
	./target/release/tandem run scenes/outdoor_follow.toml --out runs/demo

test: setup
	$(CARGO) test --release --locked --workspace

bench: build
	./target/release/tandem bench physics
	./target/release/tandem bench sensors
	./target/release/tandem bench loop
	./target/release/tandem bench tracker

clean-runs:
	rm -rf runs
