#include "scattering.h"
typedef struct {
    Scattering M;
} ModelData;
