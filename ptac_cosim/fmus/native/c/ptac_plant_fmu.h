/* ptac_plant_fmu.h - the plant FMU's model block (ptac_plant_fmu.c), for the generated
 * variable table's offsets (ptac_vars.c). */
#ifndef PTAC_PLANT_FMU_H
#define PTAC_PLANT_FMU_H

#include "ptac_plant.h"

/* The parameter block: x0[i] and the plant's data (PtacPlant.data, in declaration order). */
typedef struct {
    double x0[PTAC_PLANT_MAX_N];
    PtacPlant plant;
} PtacPlantParams;

#endif
