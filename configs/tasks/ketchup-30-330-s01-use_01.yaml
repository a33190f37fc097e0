# Ketchup-300: DexMachina-comparison clip (paper, Table "ARCTIC demonstrations used in the four-hand comparison")
name: ketchup-30-330-s01-use_01
label: Ketchup-300
group: dexmachina
object: ketchup
sequence: s01/ketchup_use_01
start: 30
end: 330
motion_speed: 1.0
