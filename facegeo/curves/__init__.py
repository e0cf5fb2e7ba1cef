"""From a scan to its facial curves: level-curve extraction and the scan-to-face pipeline;
radial curves, their restoration and the radial face of a canonical mesh."""
