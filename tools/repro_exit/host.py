"""Python host: what a user of fmpy does. Exit status 134 is the abort at exit."""
import sys

import fmpy

result = fmpy.simulate_fmu(sys.argv[1], stop_time=0.5, output_interval=1e-3)
print(result)
