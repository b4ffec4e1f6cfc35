"""``python -m tests.ros2_emulator``: run the emulated robot driver."""

import sys

from tests.ros2_emulator.node import main

sys.exit(main(sys.argv[1:]))
