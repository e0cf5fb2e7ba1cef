"""The Riemannian geometry, pure numpy (arrays in, arrays out): the space of closed curves C,
the face space H, Karcher means, and the `Face` type; the elastic (SRVF) metric on curves
(`elastic`) and faces as radial curves under it (`radial_face`: `RadialFace`, distances,
Karcher means). Imports only `facegeo.core`."""
