import sys
def test_probe():
    print("MODS", [m for m in sys.modules if m in ("main","bpy") or m.startswith("main.")])
    print("PATH", sys.path[:4])
