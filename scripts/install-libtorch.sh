#!/usr/bin/env bash
# Installs the CPU libtorch 2.13.0 that tch 0.26 needs into ./.libtorch (git-ignored),
# from PyPI wheels (PyTorch's own download site is not reachable from our machines).
# Idempotent: does nothing when .libtorch already holds this version. Downloads are cached
# in ${COSEG_CACHE:-~/.cache/coseg} so that fresh clones on the same machine reuse them.
#
# What ends up in .libtorch: include/, lib/{libtorch.so,libtorch_cpu.so,libc10.so,
# libgomp*.so*, libcudart.so.13, libcupti.so.13} and nothing CUDA-kernel related, so tch
# links the CPU build only (it links CUDA when it sees libtorch_cuda.so).
set -euo pipefail

VERSION=2.13.0
root=$(cd "$(dirname "$0")/.." && pwd)
dest="$root/.libtorch"
cache="${COSEG_CACHE:-$HOME/.cache/coseg}"
wheels="$cache/wheels"

if [ -f "$dest/.coseg-libtorch-version" ] && [ "$(cat "$dest/.coseg-libtorch-version")" = "$VERSION" ] \
   && [ -f "$dest/lib/libtorch_cpu.so" ]; then
  exit 0
fi

mkdir -p "$wheels"
py=$(command -v python3 || command -v python) || { echo "install-libtorch: python3 with pip is needed to fetch the wheels" >&2; exit 1; }
fetch() { # fetch PATTERN SPEC
  if ! ls "$wheels"/$1 >/dev/null 2>&1; then
    echo "install-libtorch: downloading $2 from PyPI" >&2
    "$py" -m pip download --quiet --no-deps --only-binary=:all: --python-version 3.11 \
      --implementation cp --platform manylinux_2_28_x86_64 --platform manylinux_2_25_x86_64 \
      --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 -d "$wheels" "$2"
  fi
}
fetch "torch-$VERSION-*.whl" "torch==$VERSION"
fetch "nvidia_cuda_runtime-13.0.*.whl" "nvidia-cuda-runtime==13.0.*"
fetch "nvidia_cuda_cupti-13.0.*.whl" "nvidia-cuda-cupti==13.0.*"

staging=$(mktemp -d "$root/.libtorch.staging.XXXXXX")
trap 'rm -rf "$staging"' EXIT
echo "install-libtorch: unpacking into .libtorch" >&2
"$py" - "$wheels" "$staging" "$VERSION" <<'PY'
import glob, os, shutil, sys, zipfile
wheels, out, version = sys.argv[1:]
os.makedirs(f"{out}/lib")
def only(pattern):
    hits = sorted(glob.glob(os.path.join(wheels, pattern)))
    if not hits:
        sys.exit(f"install-libtorch: no wheel matches {pattern} in {wheels}")
    return hits[-1]
keep = ("libtorch.so", "libtorch_cpu.so", "libc10.so", "libshm.so")
with zipfile.ZipFile(only(f"torch-{version}-*.whl")) as z:
    for name in z.namelist():
        base = os.path.basename(name)
        if name.startswith("torch/include/") and not name.endswith("/"):
            target = os.path.join(out, "include", name[len("torch/include/"):])
        elif name.startswith("torch/lib/") and (base in keep or base.startswith("libgomp")):
            target = os.path.join(out, "lib", base)
        else:
            continue
        os.makedirs(os.path.dirname(target), exist_ok=True)
        with z.open(name) as src, open(target, "wb") as dst:
            shutil.copyfileobj(src, dst)
for pattern, lib in (("nvidia_cuda_runtime-13.0.*.whl", "libcudart.so.13"),
                     ("nvidia_cuda_cupti-13.0.*.whl", "libcupti.so.13")):
    with zipfile.ZipFile(only(pattern)) as z:
        names = [n for n in z.namelist() if os.path.basename(n) == lib]
        if not names:
            sys.exit(f"install-libtorch: {lib} not found in {pattern}")
        with z.open(names[0]) as src, open(os.path.join(out, "lib", lib), "wb") as dst:
            shutil.copyfileobj(src, dst)
with open(os.path.join(out, "build-version"), "w") as f:
    f.write(version + "\n")
PY
echo "$VERSION" > "$staging/.coseg-libtorch-version"
rm -rf "$dest"
mv "$staging" "$dest"
trap - EXIT
echo "install-libtorch: libtorch $VERSION (CPU) ready in $dest" >&2
