#!/bin/sh
# The load-test rows of the README's serve section, one after another (quiet machine).
cd "$(dirname "$0")/.."
L="env PYTHONPATH=src .venv/bin/python benchmarks/serve_load.py"
for args in "--clients 64 --seconds 20" "--clients 64 --seconds 20 --kill" "--clients 64 --seconds 20 --rate 10" "--clients 64 --seconds 20 --rate 15" "--clients 64 --seconds 20 --rate 20" "--mode frames --clients 8 --seconds 20" "--mode frames --frame-format npy --clients 8 --seconds 20" "--mode frames --clients 8 --seconds 20 --rate 2"; do
  echo "=== $args"
  timeout 200 $L $args 2>&1 | grep -v "^server:\|^frames:"
done
