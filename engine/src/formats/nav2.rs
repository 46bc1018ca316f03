//! Nav2 map_server maps: a PGM image plus a YAML description.
