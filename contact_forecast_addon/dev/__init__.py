"""Developer tools, run from the source tree and never shipped in the extension zip: the demo scene
(demo_scene.py, its pictures demo_pictures.py, its character's body mannequin.py), the whole-path
benchmark (whole_path_bench.py) and their runner (run.py, behind `make demo` and `make bench`). They
build scenes with bpy and reach the installed extension only through its API (cli/blender_setup.py's
load_api)."""
