# The relation between two consecutive waves of one signal in one beat, e.g. I-J or K-L.

string from_label             # first wave, e.g. I
string to_label               # second wave, e.g. J
bool valid                    # true when both waves were found
float64 interval              # time from the first wave to the second (s); NaN when not valid
float64 amplitude             # wave-to-wave amplitude, to-wave value minus from-wave value (signal unit); NaN when not valid
