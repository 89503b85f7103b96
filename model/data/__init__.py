"""What training and evaluation read: sequence files (`sequence_io`: ours, GTA-IM's, PROX's), the
windows cut from them with a cropped scene (`windows`, a torch Dataset), and stage 2's items with
their contact points (`motion_windows`). The sequences themselves come from `model/world/`.

    python -m model.data.synthetic --out DIR --sequences K --seed S     # generate a data set

World frame everywhere: Z up, metres, 30 fps.
"""
