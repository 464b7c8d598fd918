#!/bin/sh
# make-bundle.sh [--lean] OUT [PART_MiB]: Debian's YADE 2023.02a (yade-double) as a relocatable tree, to run segforce on
# a Linux machine without Debian's packages (glibc >= 2.36 and a C++ runtime with GLIBCXX_3.4.30 required,
# e.g. Ubuntu 24.04). Run on a Debian bookworm machine with yade installed. Produces
#   OUT/yade-bundle/            the tree (about 400 MiB): bin/ (python3.11, a patched yade-double launcher),
#                               lib/x86_64-linux-gnu/yade-double/ (all of YADE), lib/python3.11/ (trimmed stdlib),
#                               lib/python3/dist-packages/ (the packages YADE imports), lib/deps/ (the shared
#                               libraries they need, but glibc, libstdc++ and libgcc_s, taken from the host)
#   OUT/yade-bundle.tar.xz.NN   the tree compressed and cut into parts of PART_MiB (default 36)
# --lean (for headless runs, yade -n): the reference BLAS/LAPACK instead of OpenBLAS (with a stub for the one
# OpenBLAS function YADE calls, openblas_set_num_threads), no jedi (IPython's
# optional completer), and ICU's 30 MiB of locale data replaced by an empty table (Qt and libxml2 link ICU,
# a headless run never asks it for data): 56 instead of 68 MiB compressed, so that it fits one transfer.
# Run it with tools/yade-bundle/yade-segforce-bundle (see README.md there).
set -eu
LEAN=0
if [ "${1:-}" = "--lean" ]; then LEAN=1; shift; fi
OUT=${1:?usage: make-bundle.sh [--lean] OUT [PART_MiB]}
PART=${2:-36}
HERE=$(cd "$(dirname "$0")" && pwd)
YLIB=/usr/lib/x86_64-linux-gnu/yade-double
PY=/usr/bin/python3.11
[ -x /usr/bin/yade-double ] && [ -d "$YLIB" ] && [ -x "$PY" ] || { echo "make-bundle.sh: needs Debian's yade (apt-get install yade)" >&2; exit 1; }
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
B=$OUT/yade-bundle
rm -rf "$B"
mkdir -p "$B/bin" "$B/lib/x86_64-linux-gnu" "$B/lib/python3/dist-packages" "$B/lib/deps"

# 1. what a yade run maps and imports (the probe also imports segforce's Python package if it is on PYTHONPATH)
LIST=$OUT/probe.txt
/usr/bin/yade-double -n -x "$HERE/probe.py" "$LIST" >"$OUT/probe.log" 2>&1 || { cat "$OUT/probe.log" >&2; exit 1; }

# 2. YADE itself, whole (boot.so links every plugin library)
cp -a "$YLIB" "$B/lib/x86_64-linux-gnu/"
sed -e "1s|.*|#!/usr/bin/env python3.11|" \
    -e "s|sys.path.insert(1,'$YLIB/py')|sys.path.insert(1,os.path.join(os.environ.get('YADE_PREFIX','/usr'),'lib/x86_64-linux-gnu/yade-double/py'))|" \
    /usr/bin/yade-double >"$B/bin/yade-double"
chmod +x "$B/bin/yade-double"
grep -q "os.environ.get('YADE_PREFIX'" "$B/bin/yade-double" || { echo "make-bundle.sh: could not patch the yade-double launcher" >&2; exit 1; }
cp "$PY" "$B/bin/python3.11"

# 3. the shared libraries mapped by the run, but those of the host's C runtime
grep '^lib ' "$LIST" | cut -c5- | while read -r so; do
  case "$so" in
    "$YLIB"/*|/work/*|*/build/*) continue ;;                          # YADE (copied whole) or segforce (not part of the bundle)
    */libc.so.*|*/libm.so.*|*/libpthread.so.*|*/libdl.so.*|*/librt.so.*|*/ld-linux-x86-64.so.*|*/libresolv.so.*) continue ;;
    */libstdc++.so.*|*/libgcc_s.so.*|*/libutil.so.*|*/libnsl.so.*|*/libanl.so.*) continue ;;
    /usr/lib/python3/dist-packages/*|/usr/lib/python3.11/*) continue ;; # extension modules travel with their packages
  esac
  name=$(basename "$so")
  cp -L "$so" "$B/lib/deps/$name"
  # the soname the dynamic linker asks for (e.g. libfoo.so.1 for libfoo.so.1.2.3)
  soname=$(objdump -p "$so" 2>/dev/null | awk '/SONAME/ {print $2}')
  if [ -n "$soname" ] && [ "$soname" != "$name" ]; then ln -sf "$name" "$B/lib/deps/$soname"; fi
done
# OpenMPI loads its components and reads its configuration at MPI_Init (mpi4py)
for d in /usr/lib/x86_64-linux-gnu/openmpi /etc/openmpi; do
  if [ -d "$d" ]; then mkdir -p "$B/ompi$(dirname "$d")" && cp -a "$d" "$B/ompi$(dirname "$d")/"; fi
done

if [ $LEAN = 1 ]; then
  rm -f "$B"/lib/deps/libopenblas* "$B"/lib/deps/libblas.so* "$B"/lib/deps/liblapack.so*
  cp -L /usr/lib/x86_64-linux-gnu/blas/libblas.so.3 "$B/lib/deps/libblas.so.3"
  cp -L /usr/lib/x86_64-linux-gnu/lapack/liblapack.so.3 "$B/lib/deps/liblapack.so.3"
  # boot.so asks for libopenblas.so.0 by name; YADE's PFV and VTK parts call openblas_set_num_threads only
  printf 'void openblas_set_num_threads(int n) { (void)n; }\nint openblas_get_num_threads(void) { return 1; }\n' >"$OUT/openblasstub.c"
  gcc -shared -fPIC -Wl,-soname,libopenblas.so.0 -o "$B/lib/deps/libopenblas.so.0" "$OUT/openblasstub.c" -L"$B/lib/deps" -l:libblas.so.3 -l:liblapack.so.3
  icu=$(ls "$B"/lib/deps/libicudata.so.* 2>/dev/null | head -1)
  if [ -n "$icu" ]; then
    soname=$(objdump -p "$icu" | awk '/SONAME/ {print $2}')
    sym=$(objdump -T "$icu" | awk '/icudt[0-9]*_dat/ {print $NF}')
    printf 'const unsigned char %s[64] __attribute__((aligned(16))) = {0};\n' "$sym" >"$OUT/icustub.c"
    rm -f "$B"/lib/deps/libicudata.so*
    gcc -shared -fPIC -Wl,-soname,"$soname" -o "$B/lib/deps/$soname" "$OUT/icustub.c"
  fi
fi

# 4. Python: the stdlib without tests, GUI and packaging tools; whole top-level packages of what was imported
tar -C /usr/lib -cf - --exclude='__pycache__' --exclude='python3.11/test' --exclude='python3.11/idlelib' --exclude='python3.11/tkinter' \
    --exclude='python3.11/turtledemo' --exclude='python3.11/lib2to3' --exclude='python3.11/ensurepip' --exclude='python3.11/config-3.11-x86_64-linux-gnu' \
    --exclude='python3.11/pydoc_data' python3.11 | tar -C "$B/lib" -xf -
grep '^py /usr/lib/python3/dist-packages/' "$LIST" | cut -c4- | sed 's|/usr/lib/python3/dist-packages/\([^/]*\).*|\1|' | sort -u | while read -r top; do
  src=/usr/lib/python3/dist-packages/$top
  tar -C /usr/lib/python3/dist-packages -cf - --exclude='__pycache__' --exclude='tests' --exclude='*/tests/*' "$top" | tar -C "$B/lib/python3/dist-packages" -xf -
  # the package's .libs (numpy's OpenBLAS and the like) sit beside it under another name
  for extra in "$src.libs" "${src%.py}.libs"; do
    if [ -d "$extra" ]; then cp -a "$extra" "$B/lib/python3/dist-packages/"; fi
  done
done
# a few modules are imported lazily by IPython's shell set-up: keep their packages whole
for top in IPython traitlets prompt_toolkit pygments pexpect ptyprocess wcwidth decorator backcall pickleshare stack_data executing asttokens pure_eval past future libfuturize libpasteurize six.py mpmath numpy; do
  if [ -e "/usr/lib/python3/dist-packages/$top" ] && [ ! -e "$B/lib/python3/dist-packages/$top" ]; then
    tar -C /usr/lib/python3/dist-packages -cf - --exclude='__pycache__' --exclude='tests' "$top" | tar -C "$B/lib/python3/dist-packages" -xf -
  fi
done
for info in /usr/lib/python3/dist-packages/*.egg-info /usr/lib/python3/dist-packages/*.dist-info; do
  top=$(basename "$info" | sed 's/[-.].*//')
  if [ -e "$B/lib/python3/dist-packages/$top" ]; then cp -a "$info" "$B/lib/python3/dist-packages/"; fi
done

if [ $LEAN = 1 ]; then rm -rf "$B/lib/python3/dist-packages/jedi" "$B/lib/python3/dist-packages/parso" "$B"/lib/python3/dist-packages/jedi-* "$B"/lib/python3/dist-packages/parso-*; fi

# 5. the tree, compressed and cut
du -sh "$B" | sed 's/^/bundle tree: /'
tar -C "$OUT" -cf - yade-bundle | xz -T0 -9e >"$OUT/yade-bundle.tar.xz"
rm -f "$OUT"/yade-bundle.tar.xz.[0-9][0-9]
split -b "${PART}M" -d "$OUT/yade-bundle.tar.xz" "$OUT/yade-bundle.tar.xz."
rm -f "$OUT/yade-bundle.tar.xz"
ls -l "$OUT"/yade-bundle.tar.xz.* | awk '{printf "part %s: %.1f MiB\n", $NF, $5 / 1048576}'
