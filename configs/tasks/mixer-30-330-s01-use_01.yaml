# Mixer-300: DexMachina-comparison clip (paper, Table "ARCTIC demonstrations used in the four-hand comparison")
name: mixer-30-330-s01-use_01
label: Mixer-300
group: dexmachina
object: mixer
sequence: s01/mixer_use_01
start: 30
end: 330
motion_speed: 1.0
