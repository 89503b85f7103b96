"""Contact-aware human motion forecasting (Mao et al., NeurIPS 2022) in pure PyTorch.

Never imports bpy: the Blender side calls into this package with numpy arrays.
"""
