// Bands of a tile, shared by rasterize_fwd and rasterize_bwd (include after
// the WG spec constant). A band is 64 pixels (4 rows), or one pixel per lane
// for subgroups wider than 64; lane pixels k in [bd * PPB, (bd + 1) * PPB)
// lie in band bd. BANDS is 1, 2 or 4.
const uint BAND_PX = WG > 64u ? WG : 64u;
const uint BANDS = PX_SPLAT_TILE_PIXELS / BAND_PX;
const uint PPB = BAND_PX / WG;
const uint BAND_ROWS = BAND_PX / PX_SPLAT_TILE;
const uint WORDS = (WG + 31u) / 32u;  // ballot words

// Whether a splat (centre m, conic Q, threshold tau) can blend in band bd of
// tile (tx, ty): the binning test on the band's pixel centres.
bool band_hits(vec2 m, vec3 Q, float tau, uint tx, uint ty, uint bd) {
  vec2 first = vec2(float(tx * PX_SPLAT_TILE), float(ty * PX_SPLAT_TILE + bd * BAND_ROWS)) + 0.5;
  return rect_hits(m, Q, tau, first, first + vec2(float(PX_SPLAT_TILE - 1), float(BAND_ROWS - 1u)));
}
