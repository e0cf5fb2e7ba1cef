"""Files: mesh formats (read and write) and the stores (faces, radial faces, matrices, JSON,
npz)."""
