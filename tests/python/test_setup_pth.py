"""scripts/setup.sh's install_python_path makes `import MatterSim, vln` work for a python3 with
no PYTHONPATH: it writes a vln.pth naming <build>/python into the site directory (here a
temporary one, VLN_PYTHON_SITE), which python3 reads at start-up.

usage: test_setup_pth.py SETUP_SH BUILD_DIR
"""
import os
import subprocess
import sys
import tempfile

from support import check


def main(setup_sh, build_dir):
    with tempfile.TemporaryDirectory() as site:
        env = dict(os.environ, VLN_PYTHON_SITE=site, VLN_BUILD_DIR=os.path.abspath(build_dir),
                   VLN_SKIP_INSTALL="1")
        # Sourced, setup.sh only defines its functions (the timeout guards against it building).
        proc = subprocess.run(["bash", "-c", 'source "$0" && install_python_path', setup_sh],
                              env=env, capture_output=True, text=True, timeout=60)
        check(proc.returncode == 0, "install_python_path failed: %s" % proc.stderr)
        with open(os.path.join(site, "vln.pth")) as f:
            named = f.read().strip()
        check(named == os.path.join(os.path.abspath(build_dir), "python"),
              "vln.pth names %r" % named)
        env.pop("PYTHONPATH", None)
        probe = ("import site, sys; site.addsitedir(sys.argv[1]); import MatterSim, vln; "
                 "print(vln.__file__)")
        # -S: the machine's own site directories are not read, so a vln.pth that another
        # checkout installed there cannot shadow the one under test.
        proc = subprocess.run([sys.executable, "-S", "-c", probe, site], env=env,
                              capture_output=True, text=True, cwd=site)
        check(proc.returncode == 0 and proc.stdout.startswith(named),
              "import after vln.pth: %s%s" % (proc.stdout, proc.stderr))
    print("setup.sh vln.pth -> %s: import MatterSim, vln ok" % named)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
