#include "lti_env.h"
typedef struct {
    LtiEnv env;
} ModelData;
