"""Entry point helper for scripts that run Blender as a Python module."""
import os
import sys
import traceback


def run_main(main):
    """Run main() and leave without the bpy module's exit handlers, which can deadlock at
    interpreter exit (seen with bpy 4.5: its delayed-close thread)."""
    code = 0
    try:
        main()
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 1
    except BaseException:
        traceback.print_exc()
        code = 1
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
