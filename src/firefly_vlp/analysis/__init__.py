"""What is made of estimates and flights: scores, calibration, accuracy bounds.

============== ===============================================================================
module         analyses
============== ===============================================================================
``evaluate``   errors against ground truth, the campaign table (the 0.25 m gate, macro mean)
``calibrate``  per-LED gain and Lambertian order fitted on flights with ground truth
``crlb``       the Cramér-Rao lower bound on position error over the floor plane
``ambiguity``  Indirect-H's false heights over the floor plane
``floor_grid`` the grid the two maps share
``paper``      the Firefly paper's published results, to show beside ours
============== ===============================================================================
"""
