#ifndef VKVOL_HASH_GLSL
#define VKVOL_HASH_GLSL

// PCG hash (Jarzynski & Olano 2020). vkvol/reference.py mirrors it bit for bit, so jittered
// renders can be compared with the numpy reference.
uint pcg_hash(uint v)
{
    uint state = v * 747796405u + 2891336453u;
    uint word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

// Ray-start jitter in [0, 1) for pixel (x, y) and a seed; 24 bits so the float is exact.
float jitter01(uvec2 pixel, uint width, uint seed)
{
    uint h = pcg_hash(pixel.y * width + pixel.x + pcg_hash(seed));
    return float(h >> 8u) * (1.0 / 16777216.0);
}

#endif
