# The two commands a newcomer needs:
#   make demo   renders the built-in animated scene (out/demo.gif) and prints the frame table
#   make test   fetches the shared meshes if this machine lacks them, then runs every test
.PHONY: demo test header

demo:
	cargo run --release -- demo

test:
	dir="$$(scripts/scenes.sh)" && RTANIM_SCENES="$$dir" cargo test

# Regenerate include/rtanim.h after changing the C API (tests/header.rs checks it).
header:
	RTANIM_BLESS=1 cargo test --test header

# Install the libraries, headers (C and C++), pkg-config file and CMake package into PREFIX
# (libraries into LIBDIR, PREFIX/lib by default; DESTDIR stages the install).
PREFIX ?= /usr/local
LIBDIR ?= lib
.PHONY: install
install:
	LIBDIR="$(LIBDIR)" DESTDIR="$(DESTDIR)" scripts/install.sh "$(PREFIX)"
