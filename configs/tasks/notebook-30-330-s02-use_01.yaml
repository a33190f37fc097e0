# Notebook-300: DexMachina-comparison clip (paper, Table "ARCTIC demonstrations used in the four-hand comparison")
name: notebook-30-330-s02-use_01
label: Notebook-300
group: dexmachina
object: notebook
sequence: s02/notebook_use_01
start: 30
end: 330
motion_speed: 1.0
