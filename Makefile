# tandem: `make demo` runs the main job, `make test` the whole suite. Both run `make setup` first.
CARGO ?= cargo
export XDG_RUNTIME_DIR ?= /tmp/tandem-runtime

.PHONY: setup build demo test scenarios bench clean-runs ray-env mcap-env

setup:
	@bash scripts/setup.sh
	@mkdir -p -m 700 $(XDG_RUNTIME_DIR)

build: setup
	$(CARGO) build --release --locked

demo: build
	./target/release/tandem run scenes/outdoor_follow.toml --out runs/demo

# The Ray executor's test needs the Ray environment; the MCAP test, the Python MCAP readers.
# Formatting and clippy first: they fail in seconds where the suite takes minutes.
test: setup ray-env mcap-env
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --release --locked --workspace --all-targets -- -D warnings
	$(CARGO) test --release --locked --workspace

# Every shipped scenario against its own [expect] with the learned detector at the paper's 0.9 gate.
scenarios: build
	@bash scripts/scenarios.sh

# Pinned PyPI sets in project-local virtual environments, each from scripts/NAME-requirements.txt
# into .venv-NAME; idempotent: nothing is fetched when the pinned set is installed. Ray for
# `tandem tune --executor ray`; the Python MCAP readers tests/mcap.rs checks tandem's bags with.
ray-env: .venv-ray/.installed
mcap-env: .venv-mcap/.installed
.venv-%/.installed: scripts/%-requirements.txt
	python3 -m venv .venv-$*
	.venv-$*/bin/pip install -q --disable-pip-version-check -r $<
	touch $@

bench: build
	./target/release/tandem bench physics
	./target/release/tandem bench sensors
	./target/release/tandem bench loop
	./target/release/tandem bench tracker

clean-runs:
	rm -rf runs
