//! Hector SLAM: log-odds occupancy map pyramid, bilinear map interpolation and gradient,
//! Gauss-Newton scan-to-map matching (the paper's equations 1-12).
