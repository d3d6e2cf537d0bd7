"""The package namespace: lazily exported names keep their meaning whatever ran first."""

import subprocess
import sys


def test_transport_stays_the_function_after_its_submodule_is_imported() -> None:
    # The submodule mrs_convex.transport is imported by run_mission, scenario runs etc.;
    # Python binds a submodule onto its package after its first import, which turned
    # mc.transport into the module (found by trying the package as a new user).
    code = (
        "import mrs_convex as mc\n"
        "import mrs_convex.mission\n"
        "from mrs_convex.transport import TransportResult, transport\n"
        "assert mc.transport is transport, mc.transport\n"
        "assert callable(mc.transport)\n"
        "assert mc.TransportResult is TransportResult\n"
        "import mrs_convex.transport\n"
        "assert mc.transport is transport\n"
        "assert sys.modules['mrs_convex.transport'].transport is transport\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", "import sys\n" + code], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
