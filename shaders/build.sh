#!/usr/bin/env bash
# Recompiles the GLSL in shaders/ to the committed SPIR-V in shaders/spv/ (needs glslangValidator,
# Debian package glslang-tools). tests/shaders.rs runs the same command and fails on any difference.
set -euo pipefail
cd "$(dirname "$0")"
for shader in *.comp *.vert *.frag; do
    glslangValidator --quiet --target-env vulkan1.0 -o "spv/${shader%.*}.spv" "$shader"
done
